"""Experiments: node-graph runner, MCAP recorder, command-line tool, controller comparison, report and launch files."""
