"""pbrl.data"""
