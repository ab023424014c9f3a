"""pbrl.modules"""
