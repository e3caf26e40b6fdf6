"""onboard/link"""
