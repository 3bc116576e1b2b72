"""GUI folders of the app. Each panel wires its widgets to the controller and shows poses;
panels never call each other."""
