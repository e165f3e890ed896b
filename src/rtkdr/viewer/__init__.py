"""The 2D viewer, the HD lane map and the HTML report.

``rtkdr.viewer.lanes``     the ``rtkdr-lanes`` v1 lane map (GeoJSON): model, loader, writer
``rtkdr.viewer.matching``  lane polygons in the drive's plane and lane matching of tracks
``rtkdr.viewer.importers`` optional Lanelet2 (OSM XML) and OpenDRIVE (.xodr) importers
``rtkdr.viewer.html``      the standalone, offline plotly page (plan, time cursor, linked panels)
``rtkdr.viewer.report``    the one-file HTML report (metrics, read counts, PNG, viewer)
"""
