"""Scripted participants over HTTP: one walker per participant, and crowds of them."""
