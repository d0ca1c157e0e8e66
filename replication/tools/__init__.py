"""Tools around the library: the command line (`cli`), `make reproduce` (`reproduce`), the
README's generated blocks (`readme`), the notebooks' parameter guard (`notebook`) and the
cross-machine digests (`digests`)."""
