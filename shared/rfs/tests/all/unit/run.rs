mod output_dir;
mod record;
mod summary;
mod writer;
