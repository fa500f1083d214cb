mod cells;
mod json;
