"""``python -m executive ...`` runs the bcov-mission CLI (how ``start`` spawns its children)."""

from executive.cli import main

main()
