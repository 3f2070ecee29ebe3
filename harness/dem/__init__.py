"""harness.dem"""
