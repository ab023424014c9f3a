"""pbrl.preferences"""
