"""harness.tracks"""
