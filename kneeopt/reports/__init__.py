"""Reports: the files and figures each study writes (the only layer, with cli, that plots)."""
