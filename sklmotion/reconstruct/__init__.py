"""Shape reconstruction: part correction, stitching and rigid placement (METHOD.md step 5)."""
