"""Orchestration: files in, jobs planned, the math layers called, files out; one module per command."""
