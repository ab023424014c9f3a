# Job logging of the pbrl commands but train: third-party log records go to <job>.log in the run dir only,
# so stdout keeps the command's result (JSON); pbrl's own diagnostics go to stderr (pbrl.commands.common).
version: 1
formatters:
  simple:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  file:
    class: logging.FileHandler
    formatter: simple
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [file]
disable_existing_loggers: false
