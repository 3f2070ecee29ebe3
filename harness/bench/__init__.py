"""harness.bench"""
