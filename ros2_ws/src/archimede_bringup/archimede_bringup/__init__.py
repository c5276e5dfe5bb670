"""Launcher, recording and replay, and the command line of the Archimede stack."""
