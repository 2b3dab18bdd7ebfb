"""Benchmarks that need more than one process: today's code against an earlier release (:mod:`.release`)."""
