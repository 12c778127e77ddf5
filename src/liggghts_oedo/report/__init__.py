"""What a person looks at: PNG figures (plots) and ParaView time series (paraview) of
analysed runs."""
