"""The data stages: ``collect`` (camera images from the simulator), ``convert`` (camera images
to cortical images through a retina) and ``merge`` (artifacts of one kind into one)."""
