"""onboard/estimate"""
