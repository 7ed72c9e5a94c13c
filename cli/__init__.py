"""Command-line entry points: argument parsing and user messages only."""
