"""onboard/detect"""
