"""onboard/pad"""
