mod near;
mod separation;
