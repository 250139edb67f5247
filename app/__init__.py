"""The legible-motion study server: participant pages, 3D viewer relay, storage, dashboard."""
