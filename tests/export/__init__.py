"""Tests of pyco.export with their own small models (a package, so its conftest does not shadow tests/conftest.py)."""
