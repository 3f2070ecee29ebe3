"""harness.video"""
