"""Test harness for topic-level tests of the Super-B graph (see docs/testing.md)."""
