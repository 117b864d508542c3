"""Orchestration: config and profiles, the stage runner, executors, CLI, progress."""
