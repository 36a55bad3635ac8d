/* avr_hil: one AVR on libsimavr for rigd's firmware-in-the-loop emulator (firmware.py, via
 * ctypes in avr.py). One job: load an ELF, run the MCU paced to the wall clock, carry UART0
 * over a pty master the caller owns, and let the caller inject ADC millivolts and read the
 * data space (OCR1A/OCR1B, TCCR1x, PORTB) and the cycle count. The plant lives in Python.
 *
 * Why not simavr's uart_pty part: in Debian's simavr 1.6 its thread pushes host bytes into the
 * UART (avr_raise_irq -> the UART's cycle-timer list) with no lock, racing the AVR thread; here
 * every byte moves on the thread that runs the AVR, between instructions, once per UART byte
 * time (the UART's own cycle timers then meter them at the baud rate), so nothing is shared.
 *
 * Built by tools/build_firmware.sh:  cc -shared -fPIC avr_hil.c $(pkg-config --libs simavr)
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>

enum { LINE_PASS = 0, LINE_MUTE = 1, LINE_NOISE = 2, LINE_FLIP = 3 };  /* device -> host */
#define UCSR0B 0xC1
#define RXEN0 4
#define OUT_MAX 4096

typedef struct hil {
	avr_t *avr;
	avr_irq_t *uart_in;     /* bytes into the MCU's UART0 */
	int fd;                 /* the pty master (host side), -1: no cable */
	int room;               /* the UART's input fifo takes bytes (xon / xoff) */
	int line;               /* LINE_*: what the wire does to the device's bytes */
	int after_start;        /* LINE_FLIP: the byte after a '$' gets bit 0 flipped */
	uint32_t noise;         /* LINE_NOISE: xorshift state (deterministic junk) */
	uint8_t out[OUT_MAX];
	size_t out_len;
	uint64_t slice;         /* cycles between two services of the link and the clock */
	struct timespec t0;     /* the wall-clock instant of cycle 0 */
	/* counters, read by the caller */
	uint64_t rx_bytes, tx_bytes, sleeps;
	double max_lag_s;       /* how far the MCU fell behind the wall clock, worst case */
} hil_t;

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return t.tv_sec + t.tv_nsec * 1e-9;
}

static void on_tx(struct avr_irq_t *irq, uint32_t value, void *param)
{
	hil_t *h = param;
	uint8_t b = value & 0xFF;
	(void)irq;
	h->tx_bytes++;
	if (h->line == LINE_MUTE)
		return;
	if (h->line == LINE_NOISE && b != '\n') {
		h->noise ^= h->noise << 13; h->noise ^= h->noise >> 17; h->noise ^= h->noise << 5;
		b = 33 + h->noise % 94;
		if (b == '$')
			b = '#';
	} else if (h->line == LINE_FLIP && h->after_start) {
		b ^= 1;
	}
	h->after_start = b == '$';
	if (h->out_len < OUT_MAX)
		h->out[h->out_len++] = b;
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)value;
	((hil_t *)param)->room = 1;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	((hil_t *)param)->room = !value;
}

/* Move bytes both ways: the device's to the host now, the host's into the UART while it has
 * room and its receiver is on (a UART that is off loses them, as the real one would). */
static void service_link(hil_t *h)
{
	if (h->fd < 0) {
		h->out_len = 0;
		return;
	}
	if (h->out_len) {
		ssize_t w = write(h->fd, h->out, h->out_len);
		if (w > 0) {
			memmove(h->out, h->out + w, h->out_len - w);
			h->out_len -= w;
		}
	}
	if (!(h->avr->data[UCSR0B] & (1 << RXEN0)))
		return;
	while (h->room) {
		uint8_t b;
		if (read(h->fd, &b, 1) != 1)
			break;
		h->rx_bytes++;
		avr_raise_irq(h->uart_in, b);
	}
}

/* Never run ahead of the wall clock by more than one slice; sleep on the pty so a host byte
 * wakes the MCU at once. Behind it (a loaded machine), run flat out to catch up. */
static void pace(hil_t *h)
{
	double sim = (double)h->avr->cycle / h->avr->frequency;
	double wall = now_s() - (h->t0.tv_sec + h->t0.tv_nsec * 1e-9);
	double ahead = sim - wall;
	if (ahead <= 0.0) {
		if (-ahead > h->max_lag_s)
			h->max_lag_s = -ahead;
		return;
	}
	struct timespec ts = {0, (long)(ahead * 1e9)};
	struct pollfd p = {h->fd, POLLIN, 0};
	h->sleeps++;
	if (h->fd >= 0 && h->room)
		ppoll(&p, 1, &ts, NULL);
	else
		nanosleep(&ts, NULL);
}

/* simavr's messages: errors to stderr, the rest (ELF sections loaded, ...) dropped */
static void quiet_logger(avr_t *avr, const int level, const char *format, va_list ap)
{
	(void)avr;
	if (level <= LOG_ERROR)
		vfprintf(stderr, format, ap);
}

hil_t *hil_open(const char *elf, const char *mcu, uint32_t freq, uint32_t vcc_mv,
                uint32_t avcc_mv, uint32_t aref_mv, char *err, size_t errlen)
{
	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	avr_global_logger_set(quiet_logger);
	if (access(elf, R_OK) != 0 || elf_read_firmware(elf, &fw) != 0) {
		snprintf(err, errlen, "cannot read the firmware ELF %s: %s", elf, strerror(errno));
		return NULL;
	}
	avr_t *avr = avr_make_mcu_by_name(mcu);
	if (!avr) {
		snprintf(err, errlen, "simavr has no MCU named %s", mcu);
		return NULL;
	}
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	avr->frequency = freq;
	avr->vcc = vcc_mv;
	avr->avcc = avcc_mv;
	avr->aref = aref_mv;
	avr->log = LOG_ERROR;

	hil_t *h = calloc(1, sizeof *h);
	h->avr = avr;
	h->fd = -1;
	h->room = 1;
	h->noise = 2463534242u;
	h->slice = freq / 10000;  /* 100 us: about one UART byte time at 115200 baud */
	uint32_t flags = 0;      /* no console echo, no usleep when the firmware polls UCSR0A */
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	h->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
	                        on_tx, h);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
	                        on_xon, h);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
	                        on_xoff, h);
	clock_gettime(CLOCK_MONOTONIC, &h->t0);
	return h;
}

void hil_close(hil_t *h)
{
	if (!h)
		return;
	avr_terminate(h->avr);
	free(h);
}

/* The host end of UART0 (non-blocking from here on); -1 pulls the cable. */
void hil_attach(hil_t *h, int fd)
{
	if (fd >= 0)
		fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
	h->fd = fd;
	h->out_len = 0;
}

void hil_line(hil_t *h, int mode) { h->line = mode; }

/* Cycle 0 is now: the wall clock and the MCU's clock start together. */
void hil_sync(hil_t *h)
{
	clock_gettime(CLOCK_MONOTONIC, &h->t0);
	double sim = (double)h->avr->cycle / h->avr->frequency;
	h->t0.tv_sec -= (time_t)sim;
	h->t0.tv_nsec -= (long)((sim - (time_t)sim) * 1e9);
	if (h->t0.tv_nsec < 0) {
		h->t0.tv_nsec += 1000000000L;
		h->t0.tv_sec -= 1;
	}
}

/* Run until the cycle count reaches `until`; returns the core's state (cpu_Crashed, cpu_Done
 * end the run). */
int hil_run(hil_t *h, uint64_t until)
{
	avr_t *avr = h->avr;
	int state = avr->state;
	while (avr->cycle < until) {
		uint64_t stop = avr->cycle + h->slice;
		if (stop > until)
			stop = until;
		while (avr->cycle < stop) {
			state = avr_run(avr);
			if (state == cpu_Done || state == cpu_Crashed)
				return state;
		}
		service_link(h);
		pace(h);
	}
	return state;
}

void hil_adc(hil_t *h, int channel, uint32_t mv)
{
	avr_raise_irq(avr_io_getirq(h->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + channel), mv);
}

uint64_t hil_cycle(hil_t *h) { return h->avr->cycle; }
uint8_t hil_peek(hil_t *h, uint16_t addr) { return h->avr->data[addr]; }
uint64_t hil_rx_bytes(hil_t *h) { return h->rx_bytes; }
uint64_t hil_tx_bytes(hil_t *h) { return h->tx_bytes; }
uint64_t hil_sleeps(hil_t *h) { return h->sleeps; }
double hil_max_lag_s(hil_t *h) { return h->max_lag_s; }
