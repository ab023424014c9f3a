"""pbrl.training"""
