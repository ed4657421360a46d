"""Files a run reads and writes: meshes from Gmsh, fields.xdmf, response.csv and config.json, checkpoints,
the micro output and the ParaView pictures."""
