"""The e-skin: frames on the wire, the reader, chapter-5 contact detection, the simulated hand."""
