"""pbrl.evaluation"""
