"""Experiments: wire the agent (``controllers``) to the world and write run folders."""
