"""Helpers shared by the tests (``pythonpath = ["tests"]`` in pyproject.toml puts this
package on the path): a flying vehicle in process, a fake vehicle for the ground
station, bounded waits and log tails."""
