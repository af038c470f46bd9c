"""Multibeam echosounders' own files (Kongsberg .kmall and .all, GSF): streamed swath pings placed on the Earth."""
