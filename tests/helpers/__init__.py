"""Builders of small fixture files that several test modules share."""
