"""Vision: feature compression, matching and two-view geometric verification."""
