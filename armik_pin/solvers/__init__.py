"""Estimators: each module implements one method of :func:`armik_pin.estimate`."""
