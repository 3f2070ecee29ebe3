"""harness.analysis"""
