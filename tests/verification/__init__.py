"""Verification tests: numbers asserted against independent references."""
