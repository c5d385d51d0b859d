"""Repository-root conftest: puts the repository root on sys.path for tests."""
