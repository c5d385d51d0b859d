"""mass_rl.cpu and precision=auto: detected CPU features, mocked both ways."""

from __future__ import annotations

import pytest

from mass_rl import cpu
from mass_rl.perception.training import resolve_precision


def test_flags_are_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor : 0\nflags\t\t: fpu sse avx2 amx_bf16\n")
    assert cpu.cpu_flags(str(info)) == {"fpu", "sse", "avx2", "amx_bf16"}
    assert cpu.cpu_flags(str(tmp_path / "absent")) == frozenset()


@pytest.mark.parametrize(
    ("flags", "expected"),
    [({"avx2"}, "float32"), ({"avx2", "avx512f"}, "float32"), ({"avx512_bf16"}, "bfloat16"),
     ({"amx_bf16", "amx_tile"}, "bfloat16")],
)  # fmt: skip
def test_auto_precision_follows_the_bfloat16_units(monkeypatch, flags, expected):
    monkeypatch.setattr(cpu, "cpu_flags", lambda: frozenset(flags))
    assert resolve_precision("auto") == expected
    assert resolve_precision("float32") == "float32" and resolve_precision("bfloat16") == "bfloat16"
    with pytest.raises(ValueError, match="valid: float32, bfloat16, auto"):
        resolve_precision("fp8")


def test_benchmark_lines_name_the_cpu():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from _cli import recorder

    line = recorder("x", {"threads": 1})("ms", 1.0, "ms")
    assert {"cpu_model", "cpu_capability", "cpu_flags"} <= set(line) and line["threads"] == 1
