"""The command line and what the user sees: case files, options, progress, summaries."""
