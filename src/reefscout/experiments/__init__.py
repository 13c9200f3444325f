"""Reproductions of the thesis' tables and figures; each writes a results folder."""
