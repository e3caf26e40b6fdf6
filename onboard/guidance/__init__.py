"""onboard/guidance"""
