"""Pictures of the gas: SPH column-density projections and slices of snapshots (`treesph render`,
`treesph movie`).  `image.make_image` computes an image (Cython pixel integration in `pixels`),
`figure.draw` writes it as a PNG with matplotlib."""
