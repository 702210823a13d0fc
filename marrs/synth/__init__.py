"""The bundled synthetic interaction dataset: procedural two-person interactions in the
ReGenNet layout, modelled on NTU120's mutual actions. numpy only."""
