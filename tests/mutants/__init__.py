"""Mutants of the project's components, for tests that must tell the real thing from them."""
