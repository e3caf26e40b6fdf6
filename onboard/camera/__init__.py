"""onboard/camera"""
