"""Compositions of the layers below: from a song (and a dance) to files, previews and reports."""
