"""pad_service"""
